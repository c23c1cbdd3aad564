"""hybridscene: captured scenes to hybrid IBR views and editable PBR assets (after Prakash 2022)."""

__version__ = "0.1.0"
