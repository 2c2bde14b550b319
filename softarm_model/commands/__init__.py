"""Subcommands of ``softarm``: each module has ``add_arguments(parser)`` and ``run(args)``."""
