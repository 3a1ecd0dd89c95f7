"""gearlib component library (installed as ``gearlib.components``).

Modules, one per family, in the spirit of the Modelica Standard Library:

- :mod:`~gearlib.components.rotational`: Fixed, Inertia, Disc, Spring, Damper, SpringDamper,
  IdealGear, IdealPlanetary, torque sources and sensors (angle, speed, acceleration, torque,
  power, multi);
- :mod:`~gearlib.components.backlash`: ElastoBacklash, ElastoBacklash2 (contact modes with state
  events);
- :mod:`~gearlib.components.lossy_gear`: LossyGear (mesh efficiency and bearing friction, stuck
  or rolling, the driving side as located events), Gearbox (a LossyGear with an
  ElastoBacklash);
- :mod:`~gearlib.components.translational`: the translational domain for vehicles (MSL
  Translational): Fixed, Mass, Spring, Damper, SpringDamper, Force, ConstantForce,
  QuadraticSpeedDependentForce, the vehicle RoadLoad (rolling resistance, grade, aerodynamic
  drag), position/speed/force/power sensors, and the converters to the rotational domain
  IdealRollingWheel and IdealGearR2T;
- :mod:`~gearlib.components.sources`: the MSL Rotational sources (TorqueStep, ConstantSpeed,
  Linear/QuadraticSpeedDependentTorque, SignTorque, EddyCurrentTorque, Speed, Position,
  Accelerate);
- :mod:`~gearlib.components.blocks`: signal sources (Constant, Step, Ramp, Sine, TimeTable,
  Pulse, Trapezoid) and control blocks (Feedback, Add, Product, Gain, Integrator, FirstOrder,
  Derivative, Limiter, PID);
- :mod:`~gearlib.components.math_blocks`: Division, Abs, Sign, Max, Min, Switch (kinks and
  jumps as state events);
- :mod:`~gearlib.components.tables`: CombiTable1Ds, CombiTable2Ds (linear or C1, hold or
  linear extrapolation);
- :mod:`~gearlib.components.friction`: Clutch, Brake, OneWayClutch, BearingFriction (stick-slip
  with modes; Stribeck or table friction, multi-disk geometry);
- :mod:`~gearlib.components.electrical`: circuits, EMF and DCMotor;
- :mod:`~gearlib.components.actuators`, :mod:`~gearlib.components.loads`: clutch coils and
  dynamometers;
- :mod:`~gearlib.components.thermal`: lumped heat transfer (MSL Thermal.HeatTransfer):
  HeatCapacitor, ThermalConductor, Convection, FixedTemperature, PrescribedTemperature,
  PrescribedHeatFlow, TemperatureSensor, HeatFlowSensor, and ``ConditionalHeatPort``, the
  partial class behind ``use_heat_port``.

Heat ports: every lossy element (the friction elements, LossyGear, the rotational and
translational Damper and SpringDamper, ElastoBacklash, Resistor, the speed-dependent loads and
EddyCurrentTorque, RoadLoad) takes ``use_heat_port=True``, which adds a required ``heat_port``
out of which its loss ``loss_power`` flows as heat (``heat_port.Q_flow = -loss_power``); the
energy audit then counts that heat in the thermal network instead of as dissipated.
"""
