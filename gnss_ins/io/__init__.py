"""Readers and writers: bags (ROS1, ROS2 mcap/sqlite3) and CSV in, plain series out."""
