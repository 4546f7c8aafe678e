"""Layer 2 of 9: what a run is: the schemas of a run and of an experiment file, and the messages
that translate validation errors into file / key / expected.

- ``schema``: :class:`RunConfig` and its sections (strict pydantic models; ``base``, ``steppers``);
- ``study``: the schema of a ``[study]`` section;
- ``scenes``: the paper's scenes as configuration defaults;
- ``experiment_file``: reading an experiment file and checking its sections (``sweep.experiment``
  turns it into a planned sweep);
- ``errors``, ``messages``: ``ConfigError`` and the wording of every problem.

Imports only ``model`` (the parameter table, the steppers' defaults), never the compiled kernels,
py-pde or the I/O stack, so that validating a file is quick.
"""
