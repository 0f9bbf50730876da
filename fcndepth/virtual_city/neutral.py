"""The virtual city's options added after sets were rendered and runs trained without them, with the value that
changes nothing.

A key at its neutral value is left out of the dataset key
(:meth:`~fcndepth.virtual_city.config.GeneratorConfig.to_dict`) and of a run's config hash
(:func:`fcndepth.checkpoint.config_hash`), so that older sets keep their folder name and older runs still resume
with the newer yaml. Plain data with no imports: the checkpoint module reads it without loading the renderer.
"""

# WorldConfig options (``data.world.*``).
NEUTRAL_WORLD = {"closed_street_fraction": 0.0, "approach_fraction": 0.0, "car_wheels": False,
                 "lane_car_density": 0.0, "pedestrian_density": 0.0}
# GeneratorConfig options (``data.*``).
NEUTRAL_GENERATOR = {"ambient_occlusion": False, "canopy_shadow_fraction": 0.0}
# The residential districts' options: all left out while ``residential_fraction`` is 0.
RESIDENTIAL_KEYS = ("residential_fraction", "residential")
