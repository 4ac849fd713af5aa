voxel_size: 1.0
origin:
- -50.0
- -39.0
- -1.0
dims:
- 100
- 78
- 22
source: synthetic piazza, seed 0
metres_per_unit: 1.0
seed: 0
camera_height: 1.5
points_read: 78295
build:
  voxel_size: 1.0
  obstacle_min_z: 0.3
  obstacle_max_z: 2.0
  occupied_threshold: 1
  inflate_radius: 0.0
  outlier_neighbors: 20
  outlier_std_ratio: 2.0
  crop_percentile: 99.0
  ground_percentile: 5.0
points: 77176
cameras: 40
