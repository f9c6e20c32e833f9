"""Wire contracts shared by planner and sim: PX4 modes, scan messages, Zenoh configuration."""
