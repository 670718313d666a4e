"""The refrigeration model: parameters, presets, the physical derivation and TOML configs."""
