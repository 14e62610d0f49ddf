"""Bundled scenario presets (TOML). ``tdpa sim NAME`` finds ``NAME.toml`` here."""
