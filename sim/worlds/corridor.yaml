# A hallway along the south wall with three rooms off it; two marker boxes of different dictionaries.
# Format: docs/worlds.md.
name: corridor
defaults: {wall_thickness: 0.1, wall_height: 2.0}
robot: {start: [0.7, 0.8], yaw_deg: 0}
rooms:
  - {name: hallway, rect: [0.0, 0.0, 8.0, 1.6]}
  - {name: west, rect: [0.0, 1.6, 2.8, 6.0]}
  - {name: middle, rect: [2.8, 1.6, 5.4, 6.0]}
  - {name: east, rect: [5.4, 1.6, 8.0, 6.0]}
walls:
  - {from: [0.0, 0.0], to: [8.0, 0.0], thickness: 0.15}
  - {from: [8.0, 0.0], to: [8.0, 6.0], thickness: 0.15}
  - {from: [8.0, 6.0], to: [0.0, 6.0], thickness: 0.15}
  - {from: [0.0, 6.0], to: [0.0, 0.0], thickness: 0.15}
  - from: [0.0, 1.6]
    to: [8.0, 1.6]
    color: [0.8, 0.8, 0.86]
    doors: [{at: 2.0, width: 0.9}, {at: 4.1, width: 0.9}, {at: 6.0, width: 1.0}]
  - {from: [2.8, 1.6], to: [2.8, 6.0], color: [0.86, 0.8, 0.76]}
  - {from: [5.4, 1.6], to: [5.4, 6.0], color: [0.78, 0.84, 0.78], doors: [{at: 3.2, width: 0.9}]}
obstacles:
  - {shape: box, pose: [0.6, 3.6], size: [0.9, 1.9, 0.5], color: [0.7, 0.7, 0.9]}
  - {shape: cylinder, pose: [4.1, 4.2], radius: 0.45, height: 0.75, color: [0.6, 0.45, 0.3]}
  - {shape: box, pose: [3.4, 5.6], size: [1.0, 0.6, 1.6], yaw_deg: 0, color: [0.45, 0.35, 0.3]}
  - {shape: box, pose: [6.6, 2.4], size: [0.8, 0.5, 0.8], yaw_deg: 20, color: [0.4, 0.5, 0.45]}
  - {shape: cylinder, pose: [7.6, 0.9], radius: 0.2, height: 0.9, color: [0.3, 0.55, 0.3]}
marker_boxes:
  - pose: [1.7, 5.7]
    size: [0.4, 0.4, 0.5]
    color: [0.75, 0.6, 0.45]
    markers:
      - {dictionary: DICT_ARUCO_ORIGINAL, id: 3, side: 0.18, face: -y, height: 0.27, quiet_zone: 0.03}
  - pose: [7.7, 4.4]
    size: [0.4, 0.45, 0.5]
    color: [0.6, 0.65, 0.75]
    markers:
      - {dictionary: DICT_4X4_50, id: 21, side: 0.15, face: -x, height: 0.25, quiet_zone: 0.03}
