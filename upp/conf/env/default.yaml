# PushEnv configuration: every field and its default is upp.sim.config.EnvConfig (registered as the
# structured config env/schema, upp.structured); the reference rig of docs/conventions.md. This file
# holds only overrides (none: the defaults are the rig). Build with PushEnv(instantiate(cfg.env)).
# Scene presets: upp.sim.scenes.preset_names().
defaults:
  - schema
  - _self_
