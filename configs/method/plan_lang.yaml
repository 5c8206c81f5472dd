name: plan_lang
