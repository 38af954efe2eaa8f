"""upp's Hydra configs as the package ``upp.conf`` (the repository's top-level ``conf/`` links here):
the entry points find them in any install, editable or not; ``UPP_CONFIG_DIR`` overrides."""
