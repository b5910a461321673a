"""The experiments beyond one fit and one evaluation: data-efficiency curves and the sweep, the
departure ladder, the ManiSkill trajectory export, and the rollout videos."""
