"""Synthetic inputs for tests, benchmarks and examples: depth clouds and marker images.

Nothing in production imports this package (``tests/test_architecture.py`` checks it): a scene
whose truth is known exactly is for checking perception, not part of it. ``clouds`` renders a
depth camera's view of the board, a dough height field and clutter with sensor artefacts;
``marker_scene`` renders the IR image of the board and both ArUco markers from a known pose.
"""
