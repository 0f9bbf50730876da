"""The virtual city: a procedural world from a seed, camera trajectories, a CPU ray caster, the rendered data set.

A regular package (not a namespace one) so that a non-editable ``pip install .`` ships it: setuptools'
``find_packages`` lists only folders with an ``__init__.py``. See ``docs/virtual_city.md``.
"""
