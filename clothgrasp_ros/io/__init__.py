"""File formats: PCD clouds, dataset folders, model files."""

from .pcd import read_pcd, write_pcd

__all__ = ["read_pcd", "write_pcd"]
