"""The NLP's rows, one builder per family, each returning its blocks (RowBlock) from the
shared RowContext: dynamics, joints, timing, kinematics, bounds (boxes between nodes and
control rates), obstacles, point_at, waypoints, and between (every bound at a set
of check points); modal, the objective's modal price. planner.transcription.core
puts them in order."""
