//! Geometry for seebelow: point clouds, PLY I/O, meshes, registration and evaluation.
