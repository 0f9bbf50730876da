# Obstacle measures (fcndepth/eval/obstacles.py, object_distance.py; docs/evaluation.md), scored by
# task=evaluate (split and real frames) and task=sweep wherever the data has their truth: the virtual city's
# class and instance maps, or KITTI object frames with label_2 and LiDAR. "~obstacles" switches them off.
_target_: fcndepth.eval.obstacles.ObstacleSettings
# Sectors: the image cut into this many vertical strips of equal width, numbered 0 (leftmost) upwards.
sectors: 8
# A strip's nearest obstacle: this percentile of its obstacle pixels' depth (5: stray pixels do not decide),
# none where fewer than min_pixels qualify (LiDAR points on real frames), nothing beyond max_distance_m.
percentile: 5.0
min_pixels: 10
max_distance_m: 80.0
# Real frames: a pixel is an obstacle when it rises more than min_height_m above a flat road camera_height_m
# below a level camera (KITTI's camera: 1.65 m), for the LiDAR and the prediction alike.
camera_height_m: 1.65
min_height_m: 0.3
# "Obstacle closer than X m" alarms per sector (precision and recall); the sweep tables show sweep_alarm_m's.
alarm_thresholds_m: [5.0, 10.0, 20.0]
sweep_alarm_m: 10.0
# KITTI label_2 objects measured: these types, truncation < max_truncation, occlusion <= max_occlusion.
road_users: [Car, Van, Truck, Pedestrian, Person_sitting, Cyclist, Tram]
max_truncation: 0.5
max_occlusion: 1
# Fewer LiDAR points in a 3D box fall back to the box (its nearest face; the central box_core of the 2D box).
min_lidar_points: 5
box_core: 0.5
# Virtual city: object instances of these classes (fcndepth/virtual_city/classes.py) with enough pixels.
instance_classes: [car, pole, tree, person]
min_instance_pixels: 10
# True-distance bins of the object tables (m).
range_bins_m: [0.0, 10.0, 20.0, 40.0, 80.0]
