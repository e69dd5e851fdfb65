"""Sub-commands of ``coupled-ik``: each module has ``add_arguments(parser)`` and ``run(args)``."""
