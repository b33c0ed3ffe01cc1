"""Prompt stage: task name -> scene dict {top, bottom, style, objects, background}."""
from slotnet.registry import BackendRegistry

PROMPTS = BackendRegistry(
    "prompts",
    {
        "template": "datagen.prompts.template",  # seeded choices from word lists, no weights
        "llama": "datagen.prompts.llama",  # transformers causal LM with a chat template
    },
)
