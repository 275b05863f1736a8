"""Subcommands of the ``dpcn`` CLI; each module exposes ``add_parser(subparsers)``."""
