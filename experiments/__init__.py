"""The paper's experiments as code and TOML configs."""
