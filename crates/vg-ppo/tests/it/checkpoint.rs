//! Save/load round trips, and clear errors for bad files.

use vg_ppo::{EnvDims, Policy, Ppo, PpoError};

use crate::common::{PointMass, small_config};

fn trained() -> (Ppo, PointMass) {
    let mut env = PointMass::new(4);
    let cfg = vg_ppo::PpoConfig {
        num_steps: 32,
        num_minibatches: 2,
        ..small_config()
    };
    let mut ppo = Ppo::new(cfg, EnvDims::of(&env), 5).unwrap();
    ppo.iterate(&mut env).unwrap();
    ppo.iterate(&mut env).unwrap();
    (ppo, env)
}

const OBS: [f32; 6] = [0.1, 0.9, -1.5, 0.0, 0.7, -0.7];

#[test]
fn round_trip_gives_identical_actions() {
    let (ppo, env) = trained();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("policy.json");
    ppo.save(&path).unwrap();
    let want = ppo.act_deterministic(&OBS).unwrap();
    let p = Policy::load_for(&path, 2, 1).unwrap();
    assert_eq!(p.act_deterministic(&OBS).unwrap(), want);
    assert_eq!(p.config(), ppo.config());
    assert_eq!(p.obs_rms(), ppo.policy().obs_rms());
    let resumed = Ppo::load(&path, EnvDims::of(&env), 6).unwrap();
    assert_eq!(resumed.act_deterministic(&OBS).unwrap(), want);
    // the progress comes back, so the step budget and the schedule continue
    assert_eq!(resumed.iteration(), 2);
    assert_eq!(resumed.global_step(), ppo.global_step());
    assert_eq!(ppo.global_step(), 2 * 32 * 4);
    assert_eq!(p.progress().map(|p| p.iteration), Some(2));
    // a bare policy written by Policy::save has none
    let bare = dir.path().join("bare.json");
    p.save(&bare).unwrap();
    assert_eq!(Policy::load(&bare).unwrap().progress(), None);
    std::fs::remove_file(&bare).unwrap();
    // Only the checkpoint is left in the folder: no temporary file.
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names, vec![std::ffi::OsString::from("policy.json")]);
}

#[test]
fn metadata_travels_with_the_checkpoint_and_the_policy() {
    let (mut ppo, env) = trained();
    let dir = tempfile::tempdir().unwrap();
    let (plain, tagged) = (
        dir.path().join("plain.json"),
        dir.path().join("tagged.json"),
    );
    ppo.save(&plain).unwrap();
    // none set: the file has no metadata key at all (older readers see the same file)
    let text = std::fs::read_to_string(&plain).unwrap();
    assert!(!text.contains("\"metadata\""));
    assert_eq!(Policy::load(&plain).unwrap().metadata(), None);
    let meta = serde_json::json!({"reference-sha256": "ab12", "env": {"control-hz": 30.0}});
    ppo.set_metadata(Some(meta.clone()));
    ppo.save(&tagged).unwrap();
    let p = Policy::load(&tagged).unwrap();
    assert_eq!(p.metadata(), Some(&meta));
    // a resumed trainer keeps writing it, and a bare policy re-saved keeps it
    let resumed = Ppo::load(&tagged, EnvDims::of(&env), 6).unwrap();
    let again = dir.path().join("again.json");
    resumed.save(&again).unwrap();
    assert_eq!(Policy::load(&again).unwrap().metadata(), Some(&meta));
    p.save(&again).unwrap();
    assert_eq!(Policy::load(&again).unwrap().metadata(), Some(&meta));
}

#[test]
fn saving_again_replaces_the_file_atomically() {
    let (mut ppo, mut env) = trained();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("policy.json");
    ppo.save(&path).unwrap();
    // A stale, half-written temporary file (a writer killed mid-write) changes nothing.
    std::fs::write(dir.path().join(".policy.json.tmp-1"), b"{\"format\":").unwrap();
    ppo.iterate(&mut env).unwrap();
    ppo.save(&path).unwrap();
    let p = Policy::load(&path).unwrap();
    assert_eq!(
        p.act_deterministic(&OBS).unwrap(),
        ppo.act_deterministic(&OBS).unwrap()
    );
}

#[test]
fn bad_files_are_errors_not_panics() {
    let (ppo, env) = trained();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("policy.json");
    ppo.save(&path).unwrap();
    let bytes = std::fs::read(&path).unwrap();

    let missing = Policy::load(dir.path().join("nope.json")).unwrap_err();
    assert!(matches!(missing, PpoError::Io { .. }), "{missing:?}");

    let cut = dir.path().join("cut.json");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let e = Policy::load(&cut).unwrap_err();
    assert!(matches!(e, PpoError::Parse { .. }), "{e:?}");
    assert!(e.to_string().contains("cut.json"), "{e}");

    let empty = dir.path().join("empty.json");
    std::fs::write(&empty, b"").unwrap();
    assert!(matches!(Policy::load(&empty), Err(PpoError::Parse { .. })));

    let text = String::from_utf8(bytes.clone()).unwrap();
    let renamed = dir.path().join("renamed.json");
    std::fs::write(
        &renamed,
        text.replacen("actor.0.weight", "actor.9.weight", 1),
    )
    .unwrap();
    let e = Policy::load(&renamed).unwrap_err();
    assert!(matches!(e, PpoError::Corrupt { .. }), "{e:?}");

    let e = Policy::load_for(&path, 3, 1).unwrap_err();
    assert!(
        matches!(
            e,
            PpoError::DimMismatch {
                what: "obs_dim",
                expected: 3,
                found: 2,
                ..
            }
        ),
        "{e:?}"
    );
    let e = Ppo::load(
        &path,
        EnvDims {
            action_dim: 2,
            ..EnvDims::of(&env)
        },
        0,
    )
    .unwrap_err();
    assert!(
        matches!(
            e,
            PpoError::DimMismatch {
                what: "action_dim",
                ..
            }
        ),
        "{e:?}"
    );
    assert!(e.to_string().contains("action_dim"), "{e}");
}

#[test]
fn wrong_observation_length_is_an_error() {
    let (ppo, _) = trained();
    assert!(matches!(
        ppo.act_deterministic(&[1.0, 2.0, 3.0]),
        Err(PpoError::Shape { .. })
    ));
    assert!(matches!(
        ppo.act_deterministic(&[]),
        Err(PpoError::Shape { .. })
    ));
}

/// Env var that turns [`save_loop_child`] into a process that saves to the given path forever.
const SAVE_LOOP: &str = "VG_PPO_SAVE_LOOP";

fn big_policy() -> Policy {
    let cfg = vg_ppo::PpoConfig {
        hidden_sizes: vec![256, 256],
        ..small_config()
    };
    Policy::new(&cfg, 64, 8, 1)
}

/// Not a test on its own: the child process of `kill_9_mid_save_leaves_the_last_good_file`.
/// After its first save it creates `<path>.ready`, then keeps saving.
#[test]
#[ignore = "helper process, run by kill_9_mid_save_leaves_the_last_good_file"]
fn save_loop_child() {
    let Some(path) = std::env::var_os(SAVE_LOOP) else {
        return;
    };
    let path = std::path::PathBuf::from(path);
    let p = big_policy();
    p.save(&path).unwrap();
    std::fs::write(path.with_extension("ready"), b"").unwrap();
    loop {
        p.save(&path).unwrap();
    }
}

#[test]
fn kill_9_mid_save_leaves_the_last_good_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("policy.json");
    let ready = path.with_extension("ready");
    big_policy().save(&path).unwrap();
    let mut interrupted = 0;
    for delay_ms in [3, 17, 29, 41] {
        let _ = std::fs::remove_file(&ready);
        let mut child = std::process::Command::new(std::env::current_exe().unwrap())
            .args([
                "--exact",
                "checkpoint::save_loop_child",
                "--ignored",
                "--test-threads=1",
            ])
            .env(SAVE_LOOP, &path)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap();
        let t0 = std::time::Instant::now();
        while !ready.exists() {
            assert!(t0.elapsed().as_secs() < 60, "the save loop never started");
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
        std::thread::sleep(std::time::Duration::from_millis(delay_ms));
        child.kill().unwrap(); // SIGKILL on Unix
        child.wait().unwrap();
        let p = Policy::load_for(&path, 64, 8).unwrap();
        assert_eq!(p.num_parameters(), big_policy().num_parameters());
        // A killed writer leaves its temporary file (named after its pid) behind.
        interrupted = std::fs::read_dir(dir.path()).unwrap().count() - 2;
    }
    eprintln!("kill -9 test: {interrupted} of 4 writers killed mid-write");
}
