"""sdfc_description: data-only package (URDF, MJCF, the paper tables as YAML)."""
