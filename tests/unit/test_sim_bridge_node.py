"""sim_bridge's node in-process: a simulation loop that dies takes the node down with it."""

from head_kinematics.description import ALL_JOINTS
import rclpy
from rclpy.executors import SingleThreadedExecutor

from sim_bridge.sim_bridge_node import SimBridgeNode
from support.rosgraph import new_domain_id, wait_for


def test_a_failing_simulation_loop_sets_the_nodes_fatal_error():
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=new_domain_id())
    node = SimBridgeNode(context=context, parameter_overrides=[
        rclpy.parameter.Parameter('camera_rate', value=1.0)])
    try:
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        assert node.fatal_error is None

        def boom():
            raise RuntimeError('physics server gone')
        node.sim.step = boom
        wait_for(lambda: node.fatal_error is not None, 20.0, 'the loop to fail')
        assert 'physics server gone' in str(node.fatal_error)
        assert not node._thread.is_alive()
    finally:
        node.destroy_node()
        rclpy.shutdown(context=context)


def test_the_broadcaster_parameters_reach_the_simulation():
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=new_domain_id())
    P = rclpy.parameter.Parameter
    node = SimBridgeNode(context=context, parameter_overrides=[
        P('camera_rate', value=1.0), P('joint_state_layout', value='split'),
        P('extra_joints', value=['caster_swivel']),
        P('joint_names', value=[f'r_{n}' for n in ALL_JOINTS])])
    try:
        assert node.sim.extra_joints == ('caster_swivel',)
        assert node.sim.layout == 'split'
        assert node.sim.joint_state('wheels')[0] == ('r_left_wheel', 'r_right_wheel',
                                                     'caster_swivel')
    finally:
        node.destroy_node()
        rclpy.shutdown(context=context)
