# Paper Sec. IV-C: unseen 115 x 34 x 34 mm objects in the Table I settings (10 real trials each).
name: unseen
episodes_per_setting: 30
settings:
  displacement: unseen/displacement
  grouping: unseen/grouping
  singulation: unseen/singulation
