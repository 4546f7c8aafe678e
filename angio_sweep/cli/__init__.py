"""Layer 9 of 9, the top: the ``angio-sweep`` command, thin over the packages below.

``main`` parses the command line over ``registry.COMMANDS``, the one table of commands; each
command is a module here (``run``, ``validate``, ``plan``, ``status``, ``plot``, ``suggest``, ...),
imported only when it is used.
"""
