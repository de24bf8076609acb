//! Dead nodes (processes killed with SIGKILL while registered in a service) are removed per instance: a client's
//! start and a publisher's creation of its services remove the dead nodes registered in their own instance's
//! services only, and leave those of another instance, whose management data may be damaged (walking a damaged
//! one aborted every node creation in the root, the next gateway's included). A process that died while
//! removing them leaves a mark, and the others skip that step for ten minutes.

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant, SystemTime};

use tau_ipc::services::{dead_node_mark, remove_dead_nodes};
use tau_ipc::state::{PHASES, STATE_VERSION};
use tau_ipc::{PhaseSummary, PublisherSettings, Reader, ServiceNames, State, StateSource, publisher};

/// The instance the helper opens.
const HELPER: &str = "TAU_DEAD_NODE_HELPER_INSTANCE";

/// The tests count dead nodes: one at a time.
static SERIAL: Mutex<()> = Mutex::new(());

struct Counting(u64);

impl StateSource for Counting {
    fn pop(&mut self) -> Option<State> {
        self.0 += 1;
        self.0.is_multiple_of(2).then(|| State { version: STATE_VERSION, cycle: self.0, ..State::default() })
    }
    fn dropped(&self) -> u64 {
        0
    }
    fn take_phase_summaries(&mut self) -> [PhaseSummary; PHASES] {
        [PhaseSummary::default(); PHASES]
    }
}

/// Run by [`killed_reader`] in a child process: opens the state service of the instance in `HELPER`, prints
/// `connected` and reads until it is killed.
#[test]
#[ignore = "a helper the tests below run in a child process"]
fn helper_a_reader_that_is_killed() {
    let Ok(instance) = std::env::var(HELPER) else {
        return; // run by hand (`--include-ignored`): there is nothing to open
    };
    let mut r = Reader::<State>::new(ServiceNames::new(&instance).unwrap(), "doomed", 4).unwrap();
    let t = Instant::now();
    while !r.connect().unwrap() {
        assert!(t.elapsed() < Duration::from_secs(10), "the service exists");
        std::thread::sleep(Duration::from_millis(10));
    }
    #[allow(clippy::print_stdout)] // the word the parent waits for, on the pipe it reads
    {
        println!("connected");
    }
    loop {
        let _ = r.receive();
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// A reader of `names`' state service in another process, killed with SIGKILL once it has opened it: a dead node
/// registered in that service.
fn killed_reader(names: &ServiceNames) {
    /// Kills the helper also when an assertion fails first.
    struct Killed(std::process::Child);
    impl Drop for Killed {
        fn drop(&mut self) {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
    let mut child = Killed(
        Command::new(std::env::current_exe().unwrap())
            .args(["--exact", "helper_a_reader_that_is_killed", "--ignored", "--nocapture", "--test-threads=1"])
            .env(HELPER, names.instance())
            .stdout(Stdio::piped())
            .spawn()
            .unwrap(),
    );
    let out = child.0.stdout.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(out).lines().map_while(Result::ok) {
            let _ = tx.send(line);
        }
    });
    // The harness prints `test helper_a_reader_that_is_killed ... ` before the helper's own word.
    let t = Instant::now();
    while !rx.recv_timeout(Duration::from_secs(10)).is_ok_and(|l| l.ends_with("connected")) {
        assert!(t.elapsed() < Duration::from_secs(20), "the helper opened the service");
    }
}

fn names(tag: &str) -> ServiceNames {
    ServiceNames::new(&format!("tau-test-{}-{tag}", std::process::id())).unwrap()
}

#[test]
fn an_instance_removes_its_own_dead_nodes_and_leaves_another_instances_to_it() {
    let _serial = SERIAL.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
    let (a, b) = (names("dead-a"), names("dead-b"));
    // (Their own removals end before the readers die, so the removals below are the only ones.)
    let (pa, pb) = (publisher_after_its_removal(&a), publisher_after_its_removal(&b));
    killed_reader(&a);
    killed_reader(&b);
    let first = remove_dead_nodes(&a);
    assert!(first.removed >= 1 && first.foreign >= 1, "a's dead reader removed, b's left: {first:?}");
    let again = remove_dead_nodes(&a);
    assert_eq!((again.removed, again.failed), (0, 0), "none of a's left: {again:?}");
    let of_b = remove_dead_nodes(&b);
    assert!(of_b.removed >= 1, "b's dead reader was left to b: {of_b:?}");
    pa.stop().unwrap();
    pb.stop().unwrap();
}

/// A publisher and the end of its removal of dead nodes (on a thread of its own).
fn publisher_after_its_removal(names: &ServiceNames) -> tau_ipc::PublisherHandle {
    let p = publisher::spawn(Counting(0), PublisherSettings::new(names.clone())).unwrap();
    let t = Instant::now();
    while p.dead_node_steps() == 0 {
        assert!(t.elapsed() < Duration::from_secs(20), "the removal of dead nodes ended");
        std::thread::sleep(Duration::from_millis(5));
    }
    p
}

/// Sets the mark of `names`' removal of dead nodes, dated `age_s` ago (negative: in the future).
fn mark_dated(names: &ServiceNames, age_s: i64) {
    let now = SystemTime::now();
    let at = if age_s >= 0 {
        now - Duration::from_secs(age_s.unsigned_abs())
    } else {
        now + Duration::from_secs(age_s.unsigned_abs())
    };
    let f = std::fs::File::options().create(true).truncate(false).write(true).open(dead_node_mark(names.instance()));
    f.unwrap().set_modified(at).unwrap();
}

#[test]
fn a_gateway_that_finds_the_mark_of_one_that_died_removing_dead_nodes_skips_that_step_for_ten_minutes() {
    let _serial = SERIAL.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
    let c = names("dead-mark");
    let mark = dead_node_mark(c.instance());
    let _ = std::fs::remove_file(&mark);
    // Without a mark the publisher removes the dead reader of its service.
    let first = publisher_after_its_removal(&c);
    killed_reader(&c);
    first.stop().unwrap();
    let second = publisher_after_its_removal(&c);
    let left = remove_dead_nodes(&c);
    assert_eq!((left.removed, left.failed, &left.skipped), (0, 0, &None), "the publisher removed it: {left:?}");
    assert!(!mark.exists(), "and took its mark away");
    killed_reader(&c);
    second.stop().unwrap();

    // A mark of a minute ago: a process died while removing dead nodes. The next publisher (and a client) leaves
    // them and the mark.
    mark_dated(&c, 60);
    let third = publisher_after_its_removal(&c);
    assert!(mark.exists(), "the mark stays");
    let skipped = remove_dead_nodes(&c);
    assert!(skipped.skipped.as_deref().is_some_and(|w| w.contains("died")), "a client skips too: {skipped:?}");
    std::fs::remove_file(&mark).unwrap();
    let left = remove_dead_nodes(&c);
    assert!(left.removed >= 1, "the publisher had left the dead reader: {left:?}");
    killed_reader(&c);
    third.stop().unwrap();

    // Eleven minutes old, or dated in the future (a clock step; somebody's `touch`): the next publisher tries
    // again.
    for age_s in [660, -3600] {
        mark_dated(&c, age_s);
        let next = publisher_after_its_removal(&c);
        let left = remove_dead_nodes(&c);
        assert_eq!((left.removed, left.failed, &left.skipped), (0, 0, &None), "removed again ({age_s} s): {left:?}");
        assert!(!mark.exists(), "the mark is gone ({age_s} s)");
        killed_reader(&c);
        next.stop().unwrap();
    }
    let left = remove_dead_nodes(&c);
    assert!(left.removed >= 1, "{left:?}");
}
