"""Service layer: asyncio I/O (MAVLink, Zenoh, files) around the pure estimator and policy."""
