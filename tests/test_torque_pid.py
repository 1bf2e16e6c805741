"""The torque loop: motor lag, PID tracking against it, and the command mux."""

import dataclasses as dc

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Adder, ConstantVectorSource

from drake_gait.hand import finger_slice
from drake_gait.scenario import ActuatorConfig, ControllerConfig, TorqueLoopConfig
from drake_gait.sim.actuator import ActuatorModel, first_order_lag_pole
from drake_gait.systems.torque_pid import (
    TorqueCommandMux,
    TorquePid,
)

H = TorqueLoopConfig().period  # the torque loop's step (1 kHz)
ACTUATOR = ActuatorConfig()
CONTROLLER = ControllerConfig()


def test_ports_are_named():
    actuator = ActuatorModel(ACTUATOR, H, 0)
    assert actuator.get_name() == "ActuatorModel"
    assert actuator.GetInputPort("u").size() == 12
    assert actuator.GetOutputPort("tau").size() == 12
    assert actuator.GetOutputPort("tau_measured").size() == 12
    pid = TorquePid(TorqueLoopConfig(kp=1.0, ki=50.0, kd=0.0), H)
    assert pid.get_name() == "TorquePid"
    assert pid.GetInputPort("tau_cmd").size() == pid.GetInputPort("tau_measured").size() == 12
    assert pid.GetOutputPort("u").size() == 12
    # The motor has no feedthrough, so the PID can close the loop on its sensor.
    assert not actuator.HasAnyDirectFeedthrough()


def test_actuator_step_response_is_the_exact_first_order_lag():
    T = ACTUATOR.time_constant
    dut = ActuatorModel(ACTUATOR, H, 0)
    context = dut.CreateDefaultContext()
    u = np.linspace(-1.0, 2.0, 12)
    dut.GetInputPort("u").FixValue(context, u)
    a = first_order_lag_pole(T, H)
    assert a == pytest.approx(np.exp(-H / T))
    np.testing.assert_array_equal(dut.GetOutputPort("tau").Eval(context), 0.0)
    simulator = Simulator(dut, context)
    for k in (1, 2, 5, 20, 100):
        simulator.AdvanceTo(k * H)  # the updates at 0, h, ..., (k - 1) h have run
        tau = dut.GetOutputPort("tau").Eval(context)
        np.testing.assert_allclose(tau, (1.0 - a**k) * u, rtol=1e-12, atol=1e-15)
        # Zero-order hold is exact: the samples of the continuous lag's step response.
        np.testing.assert_allclose(tau, (1.0 - np.exp(-k * H / T)) * u, rtol=1e-9, atol=1e-15)
        np.testing.assert_array_equal(dut.GetOutputPort("tau_measured").Eval(context), tau)


def test_torque_sensor_noise_has_the_configured_deviation_and_seed():
    sigma = 0.01

    def run(seed, steps=400):
        dut = ActuatorModel(dc.replace(ACTUATOR, torque_sensor_noise=sigma), H, seed)
        context = dut.CreateDefaultContext()
        dut.GetInputPort("u").FixValue(context, np.ones(12))
        simulator = Simulator(dut, context)
        errors = []
        for k in range(1, steps + 1):
            simulator.AdvanceTo(k * H)
            errors.append(
                dut.GetOutputPort("tau_measured").Eval(context)
                - dut.GetOutputPort("tau").Eval(context)
            )
        return np.array(errors)

    errors = run(1)
    assert errors.std() == pytest.approx(sigma, rel=0.05)
    assert abs(errors.mean()) < 4 * sigma / np.sqrt(errors.size)
    np.testing.assert_array_equal(run(1, 20), errors[:20])
    assert np.abs(run(2, 20) - errors[:20]).max() > 0


def test_pid_law():
    kp, ki, kd = 2.0, 50.0, 0.001
    dut = TorquePid(TorqueLoopConfig(kp=kp, ki=ki, kd=kd), H)
    context = dut.CreateDefaultContext()
    cmd = np.linspace(0.1, 0.3, 12)
    measured = 0.5 * cmd
    e = cmd - measured
    dut.GetInputPort("tau_cmd").FixValue(context, cmd)
    dut.GetInputPort("tau_measured").FixValue(context, measured)
    # First step: no integral yet, and the derivative sees the jump from e_prev = 0.
    np.testing.assert_allclose(
        dut.GetOutputPort("u").Eval(context), cmd + kp * e + kd * e / H, rtol=1e-12
    )
    simulator = Simulator(dut, context)
    simulator.AdvanceTo(10 * H)  # ten updates: Σ e h = 10 e h, and e is constant now
    np.testing.assert_allclose(
        dut.GetOutputPort("u").Eval(context), cmd + kp * e + ki * 10 * H * e, rtol=1e-12
    )


def _closed_loop(ki, cmd, offset):
    """TorquePid driving ActuatorModel, with a constant torque lost between them (e.g. friction
    in the transmission), so that the feed-forward alone would leave an error."""
    builder = DiagramBuilder()
    pid = builder.AddSystem(TorquePid(dc.replace(CONTROLLER.torque_loop, ki=ki), H))
    actuator = builder.AddSystem(ActuatorModel(ACTUATOR, H, 0))
    loss = builder.AddSystem(Adder(2, 12))
    source = builder.AddSystem(ConstantVectorSource(cmd))
    disturbance = builder.AddSystem(ConstantVectorSource(-offset * np.ones(12)))
    builder.Connect(source.get_output_port(), pid.GetInputPort("tau_cmd"))
    builder.Connect(pid.GetOutputPort("u"), loss.get_input_port(0))
    builder.Connect(disturbance.get_output_port(), loss.get_input_port(1))
    builder.Connect(loss.get_output_port(), actuator.GetInputPort("u"))
    builder.Connect(actuator.GetOutputPort("tau_measured"), pid.GetInputPort("tau_measured"))
    builder.ExportOutput(actuator.GetOutputPort("tau"), "tau")
    diagram = builder.Build()
    simulator = Simulator(diagram)
    history = []
    for k in range(1, 1001):
        simulator.AdvanceTo(k * H)
        history.append(diagram.GetOutputPort("tau").Eval(simulator.get_context()).copy())
    return np.array(history)


def test_pid_tracks_a_step_with_zero_steady_state_error():
    cmd = np.linspace(-0.2, 0.3, 12)
    offset = 0.02
    tau = _closed_loop(CONTROLLER.torque_loop.ki, cmd, offset)
    np.testing.assert_allclose(tau[-1], cmd, atol=1e-6)
    # It settles (a stable loop), within a fraction of a second at the scenario's gains.
    assert np.abs(tau[500:] - cmd).max() < 1e-3 * np.abs(cmd).max() + 1e-4
    # Without the integral the lost torque stays lost: the test above needs the I term.
    no_integral = _closed_loop(0.0, cmd, offset)
    np.testing.assert_allclose(
        cmd - no_integral[-1], offset / (1 + CONTROLLER.torque_loop.kp), rtol=1e-6
    )


def _mux(breaking, planner, manipulation, period=CONTROLLER.period):
    dut = TorqueCommandMux(period)
    context = dut.CreateDefaultContext()
    dut.GetInputPort("breaking_finger").FixValue(context, [float(breaking)])
    dut.GetInputPort("planner_tau").FixValue(context, planner)
    dut.GetInputPort("manipulation_tau").FixValue(context, manipulation)
    return dut, context


PLANNER = np.arange(1.0, 13.0)
MANIPULATION = -np.arange(1.0, 13.0)


def test_mux_all_holding_takes_the_manipulation_torques():
    dut, context = _mux(-1, PLANNER, MANIPULATION)
    context.SetDiscreteState(dut.EvalUniquePeriodicDiscreteUpdate(context))
    np.testing.assert_array_equal(dut.GetOutputPort("tau_cmd").Eval(context), MANIPULATION)


def test_mux_breaking_finger_takes_the_planner_torques():
    dut, context = _mux(2, PLANNER, MANIPULATION)
    context.SetDiscreteState(dut.EvalUniquePeriodicDiscreteUpdate(context))
    expected = MANIPULATION.copy()
    expected[finger_slice(2)] = PLANNER[finger_slice(2)]
    np.testing.assert_array_equal(dut.GetOutputPort("tau_cmd").Eval(context), expected)


def test_mux_samples_each_period_and_holds_in_between():
    period = CONTROLLER.period
    dut, context = _mux(-1, PLANNER, MANIPULATION, period)
    np.testing.assert_array_equal(dut.GetOutputPort("tau_cmd").Eval(context), 0.0)
    simulator = Simulator(dut, context)
    simulator.AdvanceTo(0.0)  # the update at t = 0
    np.testing.assert_array_equal(dut.GetOutputPort("tau_cmd").Eval(context), MANIPULATION)
    dut.GetInputPort("manipulation_tau").FixValue(context, 2 * MANIPULATION)
    dut.GetInputPort("breaking_finger").FixValue(context, [0.0])
    simulator.AdvanceTo(0.95 * period)  # held: the new inputs are not seen yet
    np.testing.assert_array_equal(dut.GetOutputPort("tau_cmd").Eval(context), MANIPULATION)
    simulator.AdvanceTo(1.05 * period)  # the update at t = period
    expected = 2 * MANIPULATION
    expected[finger_slice(0)] = PLANNER[finger_slice(0)]
    np.testing.assert_array_equal(dut.GetOutputPort("tau_cmd").Eval(context), expected)


def test_mux_never_passes_a_non_finite_torque():
    dut, context = _mux(-1, PLANNER, MANIPULATION)
    context.SetDiscreteState(dut.EvalUniquePeriodicDiscreteUpdate(context))
    bad = MANIPULATION.copy()
    bad[[1, 7]] = [np.nan, np.inf]
    dut.GetInputPort("manipulation_tau").FixValue(context, bad)
    context.SetDiscreteState(dut.EvalUniquePeriodicDiscreteUpdate(context))
    np.testing.assert_array_equal(dut.GetOutputPort("tau_cmd").Eval(context), MANIPULATION)


def test_the_loop_and_the_motors_step_at_the_loop_s_period_not_the_plant_s():
    """The paper's torque loop runs faster than the controller (§2): at 1 kHz while the plant
    steps at 2 ms, and at whatever period the scenario gives it."""
    from drake_gait.diagram import build_diagram
    from drake_gait.scenario import load_scenario

    for period in (0.001, 0.0005):
        scenario = load_scenario(None, [f"controller.torque_loop.period={period}"])
        handles = build_diagram(scenario)
        assert handles.world.plant.time_step() == scenario.plant.time_step == 0.002
        pid = handles.diagram.GetSubsystemByName("TorquePid").GetSubsystemByName("pid")
        motor = handles.diagram.GetSubsystemByName("ActuatorModel").GetSubsystemByName("motor_lag")
        assert pid.time_period() == motor.time_period() == period
        assert motor.A()[0, 0] == pytest.approx(first_order_lag_pole(ACTUATOR.time_constant,
                                                                     period))
