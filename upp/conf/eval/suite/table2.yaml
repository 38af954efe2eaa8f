# Paper Table II clutter: 3 and 5 objects for displacement and grouping, two clusters of 3 for
# singulation (the paper: 10 real trials each).
name: table2
episodes_per_setting: 30
settings:
  displacement_3: table2/displacement_3
  displacement_5: table2/displacement_5
  grouping_3: table2/grouping_3
  grouping_5: table2/grouping_5
  singulation_2clusters: table2/singulation_2clusters
