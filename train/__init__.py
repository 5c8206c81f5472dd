"""Training loops: DeepReach-style value-function training and online fine-tuning."""
