"""Subcommands of the `datagen` CLI (one module each: ``add_arguments(parser)``, ``run(args)``)."""
