# Table I scenes with VLM-like prompts: any visible pixel of the object (paper Sec. IV-E).
defaults:
  - table1
  - _self_
prompt:
  kind: vlm
