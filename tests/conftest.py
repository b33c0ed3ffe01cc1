"""Shared fixtures of the suite: the tiny-model fixtures of ``tests.helpers.tiny_models`` (tiny_models,
forced_llama, torch_one_thread) are available to every test module without importing them."""

pytest_plugins = ("tests.helpers.tiny_models", "tests.helpers.disc_build")
