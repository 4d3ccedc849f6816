# The default apartment: four rooms on 7 m x 7 m, one ArUco box in the study (top right),
# out of sight from the start in the living room (bottom left). Format: docs/worlds.md.
name: default
defaults: {wall_thickness: 0.1, wall_height: 2.0}
robot: {start: [1.0, 1.2], yaw_deg: 0}
rooms:
  - {name: living, rect: [0.0, 0.0, 3.5, 3.5]}
  - {name: bedroom, rect: [0.0, 3.5, 3.5, 7.0]}
  - {name: kitchen, rect: [3.5, 0.0, 7.0, 4.0]}
  - {name: study, rect: [3.5, 4.0, 7.0, 7.0]}
walls:
  - {from: [0.0, 0.0], to: [7.0, 0.0], thickness: 0.15}
  - {from: [7.0, 0.0], to: [7.0, 7.0], thickness: 0.15}
  - {from: [7.0, 7.0], to: [0.0, 7.0], thickness: 0.15}
  - {from: [0.0, 7.0], to: [0.0, 0.0], thickness: 0.15}
  # living | kitchen and bedroom | study
  - from: [3.5, 0.0]
    to: [3.5, 7.0]
    color: [0.8, 0.82, 0.86]
    doors: [{at: 1.7, width: 0.9}, {at: 5.5, width: 0.9}]
  # living | bedroom
  - {from: [0.0, 3.5], to: [3.5, 3.5], color: [0.86, 0.8, 0.76], doors: [{at: 2.0, width: 0.9}]}
  # kitchen | study
  - {from: [3.5, 4.0], to: [7.0, 4.0], color: [0.78, 0.84, 0.78], doors: [{at: 1.6, width: 0.9}]}
obstacles:
  - {shape: box, pose: [0.5, 2.2], size: [0.7, 1.6, 0.45], color: [0.35, 0.4, 0.6]}      # sofa
  - {shape: box, pose: [1.9, 2.3], size: [0.8, 0.5, 0.4], color: [0.55, 0.4, 0.3]}       # coffee table
  - {shape: box, pose: [5.5, 0.4], size: [2.0, 0.6, 0.9], color: [0.7, 0.7, 0.72]}       # kitchen counter
  - {shape: cylinder, pose: [5.0, 2.3], radius: 0.4, height: 0.75, color: [0.6, 0.45, 0.3]}  # table
  - {shape: box, pose: [0.8, 5.8], size: [1.4, 2.0, 0.5], color: [0.75, 0.75, 0.9]}      # bed
  - {shape: box, pose: [2.8, 6.6], size: [1.0, 0.6, 1.8], color: [0.5, 0.35, 0.25]}      # wardrobe
  - {shape: box, pose: [4.3, 6.6], size: [1.2, 0.6, 0.75], color: [0.45, 0.45, 0.45]}    # desk
  - {shape: cylinder, pose: [6.6, 4.5], radius: 0.2, height: 0.8, color: [0.3, 0.55, 0.3]}  # plant
marker_boxes:
  - pose: [6.2, 6.7]
    size: [0.4, 0.4, 0.5]
    color: [0.8, 0.65, 0.45]
    markers:
      - {dictionary: DICT_4X4_50, id: 7, side: 0.16, face: -y, height: 0.28, quiet_zone: 0.03}
