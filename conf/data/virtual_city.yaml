# The built-in procedural dataset (docs/virtual_city.md): rendered once into
# ${paths.data_dir}/virtual_city/<config hash>/ by `python -m fcndepth task=prepare data=virtual_city`
# (or automatically by the first task that needs it). Every generator field below is part of the hash,
# so a changed value renders a new set and never reuses stale frames. Larger sets are one override away:
#   data.sequences.train=200 data.frames_per_sequence=50
_target_: fcndepth.virtual_city.source.VirtualCitySource
root: ${paths.data_dir}/virtual_city
# Resolution of the items (multiples of 16); render_* default to the same.
height: 128
width: 416
render_height: null
render_width: null
# Sequences per split (disjoint seeds: no city appears in two splits) and frames per sequence.
sequences:
  train: 50
  val: 2
  test: 4
frames_per_sequence: 20
seed: 0
# Share of sequences flown by a drone (large roll/pitch, altitude changes) instead of driven by a car. 0: the main
# job's network (fcn_flow_vw, the vertical world) assumes a car camera 1.65 m above a level road, as KITTI's is;
# 0.3 was the default before it (docs/training.md), and is still the Python classes' default (GeneratorConfig,
# VirtualCitySource). +experiment=sim2real is car-only too.
drone_fraction: 0.0
# Depth ground truth ends here: sky and farther surfaces have valid = False and depth = max_depth_m.
max_depth_m: 200.0
render_distance_m: 300.0
fps: 10.0
shadows: true
shadow_texel_m: 0.4
# Darken the ground's ambient (sky) light where objects standing on it hide the sky: the dark strip under a parked
# car and along the foot of a wall (fcndepth/virtual_city/render.py: AmbientOcclusionMap; docs/virtual_city.md).
ambient_occlusion: false
# Share of sequences (drawn per sequence, from its own seed stream) whose ground is dappled by the shadows of
# foliage out of view, as KITTI's residential streets are (render.py: CanopyShadows; docs/virtual_city.md). 0: none
# (the older sets, left out of the hash).
canopy_shadow_fraction: 0.0
# City generator (fcndepth/virtual_city/world.py: WorldConfig).
world:
  size_m: 640.0
  block_m: [45.0, 95.0]
  lanes_per_direction: [1, 2]
  lane_width_m: 3.5
  parking_width_m: 2.3
  sidewalk_m: [2.5, 4.5]
  building_height_m: [12.0, 60.0]
  park_fraction: 0.2
  parked_car_density: 0.55
  street_tree_density: 0.7
  overhead_per_km: 1.5
  # Share of road segments closed by a building across the street (dead ends, T-junctions), and of car
  # sequences that drive towards one and stop 4-30 m short of its façade (docs/virtual_city.md). 0.25 brings
  # the depth histogram closest to KITTI's (task=realism), but on real frames it helped the flow network a
  # little and hurt the image network (docs/training.md), so the default stays 0 (the older cities).
  closed_street_fraction: 0.0
  approach_fraction: 0.0
  # Four wheels under every parked car's body (the road shows between them), drawn from the car's own size.
  car_wheels: false
  # Probability that a slot of a driving lane (one every 6-9 m) holds a car standing in it, heading the lane's
  # way: traffic ahead and oncoming. Car paths end at least 6 m behind it. 0: none (the older cities). At 0.15
  # the long recipe reads the real road users better and the rest of the frame a little worse (docs/training.md).
  lane_car_density: 0.0
  # Probability that a slot of a sidewalk (one every 3-8 m on each side of a road) holds a person standing or
  # walking there (class `person`; KITTI labels pedestrians and cyclists, the city had none). 0: none (the older
  # cities). +experiment=sim2real sets 0.3 (docs/training.md).
  pedestrian_density: 0.0
# Share of sequences (drawn per sequence, from its own seed stream) whose city is a residential district: the
# `world` options with `residential`'s on top. KITTI drives through such streets (houses, garages, fences close to
# a narrow road) as well as through avenues; a city of them alone helps the courtyard and alley frames and hurts
# the open roads (docs/training.md). 0 leaves both out of the hash (the older sets).
residential_fraction: 0.0
residential:
  building_height_m: [6.0, 30.0]
  lanes_per_direction: [1, 1]
  sidewalk_m: [1.5, 3.0]
  block_m: [30.0, 70.0]
# Image effects, drawn per sequence and recorded in meta.json (fcndepth/virtual_city/effects.py).
effects:
  haze_prob: 0.5
  haze_visibility_m: [400.0, 2500.0]
  motion_blur_prob: 0.1
  motion_blur_subframes: 3
  motion_blur_exposure: [0.2, 0.5]
  exposure_mean: 0.3
  exposure_std: 0.25
  exposure_drift_std: 0.02
  white_balance_std: 0.04
  noise_std: [0.002, 0.012]
# resize | crop (centre crop to the item aspect ratio, then resize) when items differ from the render.
fit: resize
# dataset() renders a missing set itself (true) or raises, asking for task=prepare (false).
auto_prepare: true
# Processes rendering sequences in parallel (not part of the hash).
workers: 2
# Renderer device (not part of the hash); cpu keeps the files byte-identical across machines.
device: cpu
