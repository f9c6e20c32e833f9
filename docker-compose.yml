# Zenoh router + simulated vehicle (MAVLink like PX4 SITL, radar plugin on Zenoh) + planner daemon,
# networked as `radarnav replay` does on loopback. Replace `sim` by a real PX4 (SITL or hardware) and
# point the planner's --mavlink at it to fly for real.
services:
  zenoh:
    image: eclipse/zenoh:1.10.0
    command: ["--no-multicast-scouting", "--listen", "tcp/0.0.0.0:7447"]
    ports: ["7447:7447"]

  sim:
    build: .
    depends_on: [zenoh]
    command: ["sim", "--mission", "missions/default.yaml", "--world", "missions/worlds/paper-room.yaml",
              "--mavlink-out", "udp:planner:14540", "--mavlink-in", "0.0.0.0:14580",
              "--zenoh-connect", "tcp/zenoh:7447", "--seed", "0"]

  planner:
    build: .
    depends_on: [zenoh, sim]
    command: ["run", "missions/default.yaml", "--mavlink", "udpin:0.0.0.0:14540",
              "--zenoh-connect", "tcp/zenoh:7447", "--seed", "0", "--out", "/runs/default"]
    volumes: ["./runs:/runs"]
