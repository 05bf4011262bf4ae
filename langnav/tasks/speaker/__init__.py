"""The speaker task: describe routes as instructions (Fried et al. 2018), augmentation, pragmatics."""
