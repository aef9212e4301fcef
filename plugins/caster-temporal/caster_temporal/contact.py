"""The ``contact`` TemporalSegmenter: skills from the gripper and the arm's torque, no model.

1. Gripper actions (:mod:`caster_temporal.signals`): the width binarized with hysteresis
   relative to the open width; each closed stretch that held something is a grasp, its
   boundary the frame the grasp settled (width, then torque), and its release the frame the
   release settled.
2. Segments: ``pick`` from the start (or the previous release) to the grasp; ``place`` from
   the grasp to the release; the frames after the last release belong to the last ``place``
   (the retreat). A grasp never released gives a ``pick`` only.
3. Entities (:mod:`caster_temporal.entities`): the picked object is the given movable object
   whose surface (at its current pose estimate, initially the scene's) is nearest the TCP at
   the grasp, if within ``max_grasp_distance_m``; otherwise the grasp held nothing given and
   gives no segment. The place target is the other given object (movable or fixed; the table
   is not an object) whose surface is nearest the held object's surface where the TCP let it
   go (``X_WO = X_WT(release) X_WT(grasp)^-1 X_WO(grasp)``, at the last frame the fingers were
   still at the held width). ``place`` entities are ``(held, target)``, anchored at the target;
   ``pick`` entities ``(held,)``.
4. A grasp of a hinged part (a handle on a door; :class:`SceneObjects.articulation`) is one
   skill from the start (or the previous release) to its release: ``open[part,parent]`` when
   the TCP's turn about the hinge takes the angle away from 0 (the pose the scene models),
   ``close[part,parent]`` when it brings it back; the part and what hangs on it stand at the new
   angle from then on.
"""

from __future__ import annotations

from collections.abc import Mapping

from caster_core.demos import Demonstration, SkillSegment
from caster_core.logs import get_logger
from caster_temporal.entities import SceneObjects
from caster_temporal.signals import check_signals, gripper_actions
from caster_temporal.specs import ContactConfig

__all__ = ["ContactSegmenter"]

WHO = "temporal_segmenter 'contact'"


class ContactSegmenter:
    """Cuts a demonstration at its settled grasps and releases (module docstring)."""

    def __init__(self, config: ContactConfig) -> None:
        self.config = config

    def segment(self, demo: Demonstration, objects: Mapping[str, str]) -> tuple[SkillSegment, ...]:
        check_signals(demo, WHO)
        log = get_logger(plugin=WHO)
        actions = [a for a in gripper_actions(demo, self.config) if a.held]
        scene = SceneObjects(demo.task.scene, objects)
        T = demo.num_frames
        segments: list[SkillSegment] = []
        start = 0
        for k, action in enumerate(actions):
            last = k == len(actions) - 1
            tcp_grasp = demo.ee_poses[action.closing]  # where the fingers began to close: the object has not moved yet
            found = scene.nearest_to_point(tcp_grasp[:3], scene.movable())
            if found is None or found[1] > self.config.max_grasp_distance_m:
                nearest = "no given movable object" if found is None else f"the nearest, '{found[0]}', is {found[1]:.3f} m away"
                log.warning("a grasp of nothing given: no pick, no place", frame=action.grasp, nearest=nearest)
                start = action.release if action.release is not None else T
                continue
            held = found[0]
            joint = scene.articulation(held)
            if joint is not None:  # a handle: the skill turns the joint it hangs on, from the start to the release
                part, parent = joint
                before = scene.angles[part]
                leaving = action.leaving if action.leaving is not None else T - 1
                scene.set_angle(part, before + scene.turn(part, tcp_grasp, demo.ee_poses[leaving]))
                name = "open" if abs(scene.angles[part]) > abs(before) else "close"
                end = T if last or action.release is None else action.release
                if start < end:
                    segments.append(SkillSegment(name, start, end, (part, parent), parent))
                if action.release is None:
                    break
                start = action.release
                continue
            if start < action.grasp:
                segments.append(SkillSegment("pick", start, action.grasp, (held,), held))
            if action.release is None or action.leaving is None:
                break
            X_WO = scene.carried(held, tcp_grasp, demo.ee_poses[action.leaving])
            target = scene.nearest_to_object(held, X_WO, scene.names)
            scene.poses[held] = X_WO
            end = T if last else action.release
            if target is None:
                log.warning("a place next to nothing given: no place segment", frame=action.release, held=held)
            elif action.grasp < end:
                segments.append(SkillSegment("place", action.grasp, end, (held, target[0]), target[0]))
            start = action.release
        return tuple(segments)
