//! The 500 Hz control tick with both arms in task-space impedance and both observers does
//! not touch the heap: a counting global allocator around 1000 ticks of the stack (estimate,
//! balance, both arms every tick) on sensor frames recorded from a closed-loop run.

use ballbot::executive::{ControlStack, Executive, Schedule};
use ballbot_arms::{Arm, TaskSpaceConfig};
use ballbot_control::stack::{BallbotStack, StackConfig};
use ballbot_control::taskspace::{effort, reach, ArmMode, TaskSpaceArms, TaskSpaceArmsConfig};
use ballbot_io::ActuatorCommand;
use ballbot_model::Model;
use ballbot_sim::SimTransport;
use ballbot_sim::{Sim, SimConfig, Variant};

#[global_allocator]
static GLOBAL: ballbot_testkit::CountingAllocator = ballbot_testkit::CountingAllocator;

fn stack() -> BallbotStack {
    let model = Model::from_urdf_str(Variant::SevenDof.urdf()).unwrap();
    let mut stack = BallbotStack::new(StackConfig::new(Variant::SevenDof)).unwrap();
    let mut c = TaskSpaceArmsConfig::new(0.002);
    for (slot, arm) in c.controllers.iter_mut().zip(Arm::BOTH) {
        *slot = Some(TaskSpaceConfig::table_5_2(arm, effort(&model, arm), reach(&model, arm).unwrap()));
    }
    stack.set_task_space(TaskSpaceArms::new(&model, c).unwrap());
    stack
}

#[test]
fn the_task_space_tick_does_not_allocate() {
    let sim = Sim::new(SimConfig::new(Variant::SevenDof)).unwrap();
    let transport = SimTransport::new(sim, 0.002).unwrap();
    let mut exec = Executive::new(transport, stack(), Schedule::default()).unwrap();
    let mut frames = Vec::with_capacity(1000);
    for k in 0..1000 {
        if k == 10 {
            let ts = exec.stack_mut().task_space_mut().unwrap();
            for arm in Arm::BOTH {
                ts.set_mode(arm, ArmMode::Task, 0.02).unwrap();
            }
        }
        frames.push(exec.step().unwrap().frame);
    }
    let stack = exec.stack_mut();
    let mut command = ActuatorCommand::default();
    let before = ballbot_testkit::allocations();
    for f in &frames {
        stack.estimate(f, f.t);
        stack.balance(f.t, Schedule::default().period, &mut command);
        stack.arms(f.t, Schedule::default().arm_period(), &mut command);
    }
    let after = ballbot_testkit::allocations();
    assert!(command.is_finite());
    let ts = stack.task_space().unwrap();
    assert!(ts.output(Arm::Right).is_some(), "the right arm ran its task-space law");
    assert_eq!(after - before, 0, "{} allocations in {} ticks", after - before, frames.len());
}
