"""The grasp node's Grasp action (``/grasp``): one goal, one episode, its feedback every step.

The action lives on a node of its own with a multi-threaded executor: a goal's execute callback
blocks for the whole episode while the grasp node keeps answering states. A goal is checked as
the CLI checks its arguments (``tog_policy.goals``): an invalid one is aborted naming the field,
the sim not reset. A goal that arrives while an episode runs is rejected, or queued with
``--queue-goals``; one that arrives while the grasp node is not active and bound to the graph's
sim (``GraspNode.not_serving``) is rejected, the reason logged.
"""

from __future__ import annotations

import rclpy
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from tog_msgs.action import Grasp

from tog_policy.episode import feedback_phase
from tog_policy.goals import goal_problem
from tog_policy.nodes.refusal import SetupError
from tog_sim.constants import INTENTS


def grasp_feedback(status) -> Grasp.Feedback:
    """Grasp action feedback from one step's episode status."""
    return Grasp.Feedback(step=status.step, phase=feedback_phase(status), lift_height_m=status.lift_height_m,
                          distance_to_target_m=status.distance_to_target_m)


class GraspAction:
    """The ``/grasp`` action server of a grasp node (``grasp``: its ``run_episode``, ``intents``,
    ``running`` lock, ``args`` and seeds)."""

    def __init__(self, grasp):
        self.grasp = grasp
        self.node = rclpy.create_node(f"{grasp.get_name()}_action")
        self.server = ActionServer(self.node, Grasp, "/grasp", execute_callback=self.execute,
                                   goal_callback=self.on_goal, cancel_callback=lambda _goal: CancelResponse.ACCEPT,
                                   callback_group=ReentrantCallbackGroup())

    def on_goal(self, _goal_request) -> GoalResponse:
        why = self.grasp.not_serving()
        if why:
            self.grasp.get_logger().warning(f"rejected a Grasp goal: {why}")
            return GoalResponse.REJECT
        if self.grasp.running.locked() and not self.grasp.args.queue_goals:
            self.grasp.get_logger().warning("rejected a Grasp goal: an episode is running (start with --queue-goals "
                                            "to queue goals instead)")
            return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    def execute(self, goal_handle):
        grasp, goal, result = self.grasp, goal_handle.request, Grasp.Result()
        problem = goal_problem(goal.object_name, goal.intention, goal.timeout_s)
        if problem:  # checked as the CLI checks its arguments; the sim is not reset
            result.message = f"invalid goal: {problem}"
            grasp.get_logger().warning(f"aborted a Grasp goal: {problem}")
            goal_handle.abort()
            return result
        with grasp.running:
            grasp.intents.goal = INTENTS[goal.intention]
            try:
                episode = grasp.run_episode(
                    goal.object_name, grasp.next_seed(), goal.timeout_s or grasp.args.timeout, record=goal.record,
                    should_cancel=lambda: goal_handle.is_cancel_requested,
                    on_feedback=lambda status: goal_handle.publish_feedback(grasp_feedback(status)))
            except SetupError as exc:
                result.message = str(exc)
                goal_handle.abort()
                return result
            finally:
                grasp.intents.goal = None
        result.success = episode.success
        result.lift_height_m = episode.lift_height_m
        result.distance_to_intent_target_m = episode.distance_to_intent_target_m
        result.distance_to_other_target_m = episode.distance_to_other_target_m
        result.bag_path = episode.bag_path
        result.message = episode.message or ("lifted and held" if episode.success else "not lifted and held")
        if episode.canceled:
            goal_handle.canceled()
        else:
            goal_handle.succeed()
        return result

    def destroy(self) -> None:
        self.server.destroy()
        self.node.destroy_node()
