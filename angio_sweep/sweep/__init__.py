"""Many runs: planning them, running them resumably, storing and reading them back.

- ``plan``: the ``[sweep]`` section, designs expanded into resolved runs with stable ids;
- ``study``: the ``[study]`` section, a design over methods, dt and grid (a study is a sweep);
- ``storage``: one netCDF file per run, written atomically; the folder manifest; the folder as one dataset;
- ``runner``: the sweep loop, over ``locks``, ``runlog``, ``backends``, ``progress`` and ``estimate``;
- ``provenance``: what every result file records about how it was made.
"""
