# A two-room flat written by hand (not shipped with PyRoboSim): a kitchen and a study joined
# by one hallway, a table and a desk, an apple and a water bottle.
params:
  name: my_flat
metadata:
  locations:
    - $DATA/example_location_data_furniture.yaml
  objects:
    - $DATA/example_object_data_food.yaml
    - $DATA/example_object_data_drink.yaml
robots:
  - name: robot
    radius: 0.1
    location: kitchen
    path_planner:
      type: rrt
      max_connection_dist: 0.5
      bidirectional: true
    path_executor:
      type: constant_velocity
rooms:
  - name: kitchen
    footprint:
      type: box
      dims: [2.0, 2.0]
    pose:
      position: {x: 0.0, y: 0.0}
    wall_width: 0.2
  - name: study
    footprint:
      type: box
      dims: [2.0, 2.0]
    pose:
      position: {x: 3.0, y: 0.0}
    wall_width: 0.2
hallways:
  - room_start: kitchen
    room_end: study
    width: 0.6
    conn_method: auto
    is_open: true
    is_locked: false
locations:
  - name: table0
    category: table
    parent: kitchen
    pose:
      position: {x: -0.4, y: 0.4}
  - name: desk0
    category: desk
    parent: study
    pose:
      position: {x: 3.3, y: 0.4}
objects:
  - category: apple
    parent: table0
  - category: water
    parent: table0
