//! `omicam config ADDR ...`: the live-tuning commands from a terminal (a team sets up a robot
//! over SSH). Prints the reply and, for a change, the first frame that used it; a refusal exits
//! non-zero with every reason.

use std::time::Duration;

use anyhow::{Context, Result, bail};
use omicam_protocol::pb::{self, envelope::Body};

use omicam::client::{Client, describe_error};

/// The flags of `omicam config`.
#[derive(clap::Args)]
pub struct Args {
    /// Server address, HOST or HOST:PORT (default port 42708).
    pub addr: String,
    /// The command and its arguments.
    #[arg(required = true, num_args = 1..)]
    pub command: Vec<String>,
    /// The robot's token (default: $OMICAM_TOKEN); `get` works without one.
    #[arg(long)]
    pub token: Option<String>,
    /// Print the reply as JSON.
    #[arg(long)]
    pub json: bool,
}

impl Args {
    /// Runs the command.
    pub fn run(self) -> Result<()> {
        let Self { addr, command, token, json } = self;
        let action = parse_action(&command)?;
        let token = token.or_else(|| std::env::var("OMICAM_TOKEN").ok()).unwrap_or_default();
        super::runtime()?.block_on(run(&addr, action, &token, json))
    }
}

/// One command, parsed from the words after the address.
#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    /// Whole config, or one key.
    Get(Option<String>),
    /// `KEY=VALUE` edits, applied together.
    Set(Vec<(String, String)>),
    /// Save to the robot's file.
    Save,
    /// Reload the file.
    Reload,
    /// Drop unsaved edits.
    Revert,
    /// Pause or resume processing.
    Pause(bool),
    /// List venue profiles.
    ProfileList,
    /// Save the running calibration as a profile.
    ProfileSave(String),
    /// Put a profile in force.
    ProfileLoad(String),
    /// Keys that differ between two profiles (`running` is the running config).
    ProfileDiff(String, String),
    /// Put a profile file from this machine in force (say B, saved from a replay review).
    ProfileApply(std::path::PathBuf),
    /// Save the newest camera frame to a frame set on the robot.
    Capture(String),
    /// Run the vision in force on every frame of a frame set.
    CheckSet(String),
    /// Pause the robot on one frame of a frame set.
    ShowSet(String, String),
}

/// Parses `get [KEY] | set KEY=VALUE... | save | reload | revert | pause | resume | profile ... | capture SET`.
pub fn parse_action(words: &[String]) -> Result<Action> {
    let Some((verb, rest)) = words.split_first() else {
        bail!("expected a command: get [KEY], set KEY=VALUE..., save, reload, revert, pause or resume");
    };
    let none = |a: Action| if rest.is_empty() { Ok(a) } else { bail!("`{verb}` takes no arguments") };
    match verb.as_str() {
        "get" if rest.len() <= 1 => Ok(Action::Get(rest.first().cloned())),
        "get" => bail!("`get` takes at most one key"),
        "set" => {
            if rest.is_empty() {
                bail!("`set` needs KEY=VALUE, e.g. stream.max_fps=20 or 'vision.classes[ball].boxes=[...]'");
            }
            rest.iter()
                .map(|kv| match kv.split_once('=') {
                    Some((k, v)) if !k.trim().is_empty() => Ok((k.trim().to_string(), v.to_string())),
                    _ => bail!("`{kv}`: expected KEY=VALUE"),
                })
                .collect::<Result<_>>()
                .map(Action::Set)
        }
        "save" => none(Action::Save),
        "reload" => none(Action::Reload),
        "revert" => none(Action::Revert),
        "pause" => none(Action::Pause(true)),
        "profile" => match rest.iter().map(String::as_str).collect::<Vec<_>>()[..] {
            ["list"] => Ok(Action::ProfileList),
            ["save", name] => Ok(Action::ProfileSave(name.to_string())),
            ["load", name] => Ok(Action::ProfileLoad(name.to_string())),
            ["diff", a, b] => Ok(Action::ProfileDiff(a.to_string(), b.to_string())),
            ["apply", file] => Ok(Action::ProfileApply(file.into())),
            _ => bail!(
                "expected `profile list`, `profile save NAME`, `profile load NAME`, `profile diff A B` or `profile apply FILE`"
            ),
        },
        "resume" => none(Action::Pause(false)),
        "capture" => match rest.iter().map(String::as_str).collect::<Vec<_>>()[..] {
            [set] => Ok(Action::Capture(set.to_string())),
            _ => bail!("expected `capture SET`: the frame set to save the newest camera frame to"),
        },
        "check-set" => match rest.iter().map(String::as_str).collect::<Vec<_>>()[..] {
            [set] => Ok(Action::CheckSet(set.to_string())),
            _ => bail!("expected `check-set SET`: the frame set to run the vision in force on"),
        },
        "show-set" => match rest.iter().map(String::as_str).collect::<Vec<_>>()[..] {
            [set, file] => Ok(Action::ShowSet(set.to_string(), file.to_string())),
            _ => bail!("expected `show-set SET FILE`: the frame (as check-set names it) to pause the robot on"),
        },
        other => bail!(
            "unknown command `{other}`: expected get, set, save, reload, revert, pause, resume, profile, capture, check-set or show-set"
        ),
    }
}

/// Connects, sends the command and prints the reply.
pub async fn run(addr: &str, action: Action, token: &str, json: bool) -> Result<()> {
    let mut client = Client::connect_with_token(addr, "omicam config", token, None, Duration::from_secs(5)).await?;
    let reply = client.request(request_of(&action)?).await?;
    print_reply(reply, &action, json)
}

/// The request an action sends.
fn request_of(action: &Action) -> Result<Body> {
    Ok(match action {
        Action::Get(key) => Body::GetConfig(pb::GetConfig { key: key.clone().unwrap_or_default() }),
        Action::Set(edits) => Body::SetConfig(pb::SetConfig {
            edits: edits.iter().map(|(k, v)| pb::ConfigEdit { key: k.clone(), value_toml: v.clone() }).collect(),
        }),
        Action::Save => Body::SaveConfig(pb::SaveConfig {}),
        Action::Reload => Body::ReloadConfig(pb::ReloadConfig {}),
        Action::Revert => Body::RevertConfig(pb::RevertConfig {}),
        Action::Pause(p) => Body::SetPaused(pb::SetPaused { paused: *p }),
        Action::ProfileList => Body::ListProfiles(pb::ListProfiles {}),
        Action::ProfileSave(name) => Body::SaveProfile(pb::SaveProfile { name: name.clone() }),
        Action::ProfileLoad(name) => Body::LoadProfile(pb::LoadProfile { name: name.clone() }),
        Action::ProfileDiff(a, b) => Body::DiffProfiles(pb::DiffProfiles { a: a.clone(), b: b.clone() }),
        Action::Capture(set) => Body::CaptureFrame(pb::CaptureFrame { set: set.clone() }),
        Action::CheckSet(set) => Body::CheckFrameSet(pb::CheckFrameSet { set: set.clone() }),
        Action::ShowSet(set, file) => Body::ShowSetFrame(pb::ShowSetFrame { set: set.clone(), file: file.clone() }),
        Action::ProfileApply(file) => {
            let toml = std::fs::read_to_string(file).with_context(|| format!("cannot read {}", file.display()))?;
            Body::ApplySections(pb::ApplySections { toml, origin: file.display().to_string() })
        }
    })
}

/// Prints the server's reply to `action`; a refusal is an error naming what was refused.
fn print_reply(reply: Body, action: &Action, json: bool) -> Result<()> {
    match reply {
        Body::ConfigReply(r) => {
            if json {
                let v = serde_json::json!({
                    "key": r.key, "toml": r.toml, "dirty": r.dirty, "path": r.path, "generation": r.generation,
                });
                println!("{v}");
            } else {
                print!("{}", r.toml);
                if !r.toml.ends_with('\n') {
                    println!();
                }
                if r.dirty {
                    eprintln!(
                        "(unsaved changes; `save` writes them to {})",
                        if r.path.is_empty() { "-" } else { &r.path }
                    );
                }
            }
            Ok(())
        }
        Body::CaptureReply(c) => {
            if json {
                let v = serde_json::json!({ "path": c.path, "frame_number": c.frame_number, "frames_in_set": c.frames_in_set });
                println!("{v}");
            } else {
                println!("frame {} saved to {} ({} frames in the set)", c.frame_number, c.path, c.frames_in_set);
            }
            Ok(())
        }
        Body::FrameSetReport(r) => {
            print_frame_set(&r, json);
            Ok(())
        }
        Body::ProfileList(l) => {
            if json {
                println!("{}", serde_json::json!({ "profiles": l.names }));
            } else {
                l.names.iter().for_each(|n| println!("{n}"));
            }
            Ok(())
        }
        Body::ProfileDiff(d) => {
            if json {
                println!("{}", serde_json::json!({ "differences": d.lines }));
            } else if d.lines.is_empty() {
                println!("no differences");
            } else {
                d.lines.iter().for_each(|l| println!("{l}"));
            }
            Ok(())
        }
        Body::Ack(a) => {
            if json {
                println!("{}", serde_json::json!({ "ok": true, "effective_frame": a.effective_frame }));
            } else if a.effective_frame > 0 {
                println!("ok: in force from frame {}", a.effective_frame);
            } else if matches!(action, Action::Set(_)) {
                // In force, but no frame has used it: the frame loop is paused or stuck.
                println!("ok, but no frame used it within 5 s (is the robot paused, or its camera stopped?)");
            } else {
                println!("ok");
            }
            Ok(())
        }
        Body::Error(e) => {
            if json {
                let fields: Vec<_> =
                    e.fields.iter().map(|f| serde_json::json!({"field": f.field, "reason": f.reason})).collect();
                println!("{}", serde_json::json!({ "ok": false, "message": e.message, "fields": fields }));
            }
            bail!("{}", describe_error(&e))
        }
        other => bail!("unexpected reply {}", omicam_protocol::body_name(Some(&other))),
    }
}

/// A frame set's check, frame by frame.
fn print_frame_set(r: &pb::FrameSetReport, json: bool) {
    if json {
        let frames: Vec<_> = r
            .frames
            .iter()
            .map(|f| {
                let classes: serde_json::Map<String, serde_json::Value> =
                    f.classes.iter().map(|c| (c.class.clone(), c.pixels.into())).collect();
                serde_json::json!({
                    "file": f.file, "classes": classes, "ball": f.ball,
                    "yellow_goal": f.yellow_goal, "blue_goal": f.blue_goal,
                })
            })
            .collect();
        println!("{}", serde_json::json!({ "frames": frames }));
    } else {
        let yes = |b: bool| if b { "found" } else { "MISSING" };
        for f in &r.frames {
            let counts: Vec<String> = f.classes.iter().map(|c| format!("{} {}", c.class, c.pixels)).collect();
            println!(
                "{}: ball {}, yellow goal {}, blue goal {}; pixels: {}",
                f.file,
                yes(f.ball),
                yes(f.yellow_goal),
                yes(f.blue_goal),
                counts.join(", ")
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn words(s: &str) -> Vec<String> {
        s.split_whitespace().map(String::from).collect()
    }

    #[test]
    fn commands_parse_and_mistakes_say_what_is_expected() {
        assert_eq!(parse_action(&words("get")).unwrap(), Action::Get(None));
        assert_eq!(parse_action(&words("get stream.max_fps")).unwrap(), Action::Get(Some("stream.max_fps".into())));
        assert_eq!(
            parse_action(&words("set a=1 b.c=[1,2]")).unwrap(),
            Action::Set(vec![("a".into(), "1".into()), ("b.c".into(), "[1,2]".into())])
        );
        assert!(parse_action(&words("set a")).unwrap_err().to_string().contains("KEY=VALUE"));
        assert!(parse_action(&words("save now")).unwrap_err().to_string().contains("no arguments"));
        assert!(parse_action(&words("frobnicate")).unwrap_err().to_string().contains("unknown command"));
        assert_eq!(parse_action(&words("resume")).unwrap(), Action::Pause(false));
        assert_eq!(
            parse_action(&words("profile diff home running")).unwrap(),
            Action::ProfileDiff("home".into(), "running".into())
        );
        assert!(parse_action(&words("profile load")).unwrap_err().to_string().contains("profile load NAME"));
    }
}
