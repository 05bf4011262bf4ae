"""The speaker task: describe routes as instructions (Fried et al. 2018), augmentation, pragmatics.

Its data module is :mod:`langnav.tasks.kit.route_data`, shared with the R2R follower (:mod:`langnav.tasks.r2r`)."""
