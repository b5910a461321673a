"""ManiSkill env of Peg Insertion: ``NodeilPegInsertionSide-v1``, PegInsertionSide-v1 with the peg
half-width and hole clearance as constructor arguments (the task adapter: nodeil.tasks.peg_insertion)."""

from __future__ import annotations

import numpy as np
import sapien
import torch
from mani_skill.envs.tasks.tabletop.peg_insertion_side import PegInsertionSideEnv, _build_box_with_hole
from mani_skill.utils import common, sapien_utils
from mani_skill.utils.registration import register_env
from mani_skill.utils.structs import Actor, Pose

from nodeil.tasks.peg_insertion import PAPER_CLEARANCE, PAPER_PEG_HALF_WIDTH


@register_env("NodeilPegInsertionSide-v1", max_episode_steps=400)
class GeometryPegInsertionSideEnv(PegInsertionSideEnv):
    """PegInsertionSide-v1 whose peg half-width and hole clearance are constructor arguments."""

    def __init__(self, *args, peg_half_width: float | None = PAPER_PEG_HALF_WIDTH,
                 clearance: float = PAPER_CLEARANCE, **kwargs):
        self._peg_half_width = peg_half_width
        self._clearance = clearance
        super().__init__(*args, **kwargs)

    def _load_scene(self, options: dict):
        with torch.device(self.device):
            from mani_skill.utils.scene_builder.table import TableSceneBuilder

            self.table_scene = TableSceneBuilder(self)
            self.table_scene.build()
            rng = self._batched_episode_rng
            lengths = rng.uniform(0.085, 0.125)
            if self._peg_half_width is None:
                widths = rng.uniform(0.015, 0.025)
            else:
                rng.uniform(0.015, 0.025)  # keep the RNG stream aligned with ManiSkill's task
                widths = np.full_like(lengths, self._peg_half_width)
            # hole centre offset inside the box face, as ManiSkill randomises it
            centers = 0.5 * (lengths - widths)[:, None] * rng.uniform(-1, 1, size=(2,))
            self.peg_half_sizes = common.to_tensor(np.vstack([lengths, widths, widths])).T
            head = torch.zeros((self.num_envs, 3))
            head[:, 0] = self.peg_half_sizes[:, 0]
            self.peg_head_offsets = Pose.create_from_pq(p=head)
            hole = torch.zeros((self.num_envs, 3))
            hole[:, 1:] = common.to_tensor(centers)
            self.box_hole_offsets = Pose.create_from_pq(p=hole)
            self.box_hole_radii = common.to_tensor(widths + self._clearance)
            pegs, boxes = [], []
            for i in range(self.num_envs):
                pegs.append(self._build_peg(i, lengths[i], widths[i]))
                builder = _build_box_with_hole(self.scene, widths[i] + self._clearance, lengths[i],
                                               lengths[i], center=centers[i])
                builder.initial_pose = sapien.Pose(p=[0, 1, 0.1])
                builder.set_scene_idxs([i])
                box = builder.build_kinematic(f"box_with_hole_{i}")
                self.remove_from_state_dict_registry(box)
                boxes.append(box)
            self.peg = Actor.merge(pegs, "peg")
            self.box = Actor.merge(boxes, "box_with_hole")
            self.add_to_state_dict_registry(self.peg)
            self.add_to_state_dict_registry(self.box)

    def _build_peg(self, i: int, length: float, width: float):
        builder = self.scene.create_actor_builder()
        builder.add_box_collision(half_size=[length, width, width])
        for sign, color in ((1, "#EC7357"), (-1, "#EDF6F9")):  # orange head, white tail
            mat = sapien.render.RenderMaterial(base_color=sapien_utils.hex2rgba(color), roughness=0.5, specular=0.5)
            builder.add_box_visual(sapien.Pose([sign * length / 2, 0, 0]), half_size=[length / 2, width, width],
                                   material=mat)
        builder.initial_pose = sapien.Pose(p=[0, 0, 0.1])
        builder.set_scene_idxs([i])
        peg = builder.build(f"peg_{i}")
        self.remove_from_state_dict_registry(peg)
        return peg
