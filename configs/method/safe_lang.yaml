name: safe_lang
