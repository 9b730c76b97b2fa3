//! `nodus migrate`, `nodus user …` and `nodus token …`: administration without a server.
//! They open the same database a running server uses; SQLite's locking makes that safe.

use std::io::Read;
use std::path::PathBuf;

use clap::Subcommand;

use crate::accounts;
use crate::auth::Role;
use crate::store::{self, Db, Window};

/// Where the database is.
#[derive(Debug, Clone, clap::Args)]
pub struct DataDir {
    /// The data directory (as for `nodus serve`).
    #[arg(long, env = "NODUS_DATA_DIR", default_value = "./nodus-data")]
    pub data_dir: PathBuf,
}

impl DataDir {
    pub(super) async fn open(&self) -> anyhow::Result<Db> {
        std::fs::create_dir_all(&self.data_dir)?;
        let db = Db::open(&self.data_dir.join("nodus.db")).await?;
        db.migrate().await?;
        Ok(db)
    }
}

#[derive(Debug, Subcommand)]
pub enum UserCommand {
    /// Create a user.
    Create {
        #[command(flatten)]
        dir: DataDir,
        /// Login name: 1–64 of A–Z a–z 0–9 . _ -
        #[arg(long)]
        username: String,
        /// `admin`, `operator` or `viewer`.
        #[arg(long, default_value = "operator")]
        role: String,
        #[arg(long, default_value = "")]
        display_name: String,
        /// Read a password for browser login from standard input (first line).
        #[arg(long)]
        password_stdin: bool,
    },
    /// Set a user's browser-login password, read from standard input (first line).
    SetPassword {
        #[command(flatten)]
        dir: DataDir,
        #[arg(long)]
        username: String,
    },
    /// List users.
    List {
        #[command(flatten)]
        dir: DataDir,
    },
}

#[derive(Debug, Subcommand)]
pub enum TokenCommand {
    /// Create an API token for a user and print it (the only time it is shown).
    Create {
        #[command(flatten)]
        dir: DataDir,
        #[arg(long, default_value = "admin")]
        username: String,
        /// What the token is for.
        #[arg(long, default_value = "command line")]
        name: String,
        /// Days until it expires; without it, it does not expire.
        #[arg(long)]
        expires_in_days: Option<u32>,
    },
    /// List tokens (never their secrets).
    List {
        #[command(flatten)]
        dir: DataDir,
    },
    /// Revoke a token by its id (the prefix shown by `list`).
    Revoke {
        #[command(flatten)]
        dir: DataDir,
        id: String,
    },
}

/// `nodus import-bundle`.
#[derive(Debug, clap::Args)]
pub struct ImportBundle {
    /// The bundle directory (`nodus synth --out DIR`).
    pub dir: PathBuf,
    #[command(flatten)]
    pub data: DataDir,
    /// The study to add the trial to (created if missing).
    #[arg(long, default_value = "Synthetic trials")]
    pub study: String,
    /// The trial's name; default from the bundle's seed and frame count.
    #[arg(long)]
    pub trial: Option<String>,
    /// The user recorded as the importer.
    #[arg(long, default_value = "admin")]
    pub username: String,
}

/// `nodus import-bundle DIR`.
pub fn import_bundle(args: ImportBundle) -> anyhow::Result<()> {
    // It writes blobs: keep `nodus gc` out while it runs.
    let _lock = crate::blobs::DataDirLock::shared(&args.data.data_dir)?;
    super::runtime()?.block_on(async {
        let db = args.data.open().await?;
        let user = store::users::by_username(db.read(), &args.username)
            .await?
            .ok_or_else(|| {
                anyhow::anyhow!("no user {} (see `nodus user create`)", args.username)
            })?;
        let blobs = crate::blobs::Blobs::open(&args.data.data_dir)?;
        let naming = crate::bundle::Naming {
            study: args.study,
            trial: args.trial,
        };
        let src = crate::bundle::DirSource(args.dir);
        let prepared = {
            let (naming, blobs) = (naming.clone(), blobs.clone());
            tokio::task::spawn_blocking(move || crate::bundle::prepare(&src, &blobs, &naming))
                .await??
        };
        let done = crate::bundle::store(&db, &prepared, &naming, user.user_id).await?;
        println!(
            "imported trial {} (study {}): calibration {}, {} digitizations, {} frames, {} masks",
            done.trial_id,
            done.study_id,
            done.calibration_id,
            done.digitizations,
            done.frames,
            done.masks
        );
        db.close().await;
        Ok(())
    })
}

/// `nodus gc`.
#[derive(Debug, clap::Args)]
pub struct Gc {
    #[command(flatten)]
    pub data: DataDir,
    /// Report what would be deleted, and delete nothing.
    #[arg(long)]
    pub dry_run: bool,
}

/// `nodus gc`: deletes the stored files that nothing in the database refers to any more
/// (frames, masks, recordings, results and exports of deleted records, and cached images
/// derived from them), with their `blob` rows, and the staged bytes of recording uploads that
/// nothing waits for. It needs the data directory to itself: it refuses while a
/// server or an import holds the blob store's lock.
pub fn gc(args: Gc) -> anyhow::Result<()> {
    let dir = &args.data.data_dir;
    let Some(_lock) = crate::blobs::DataDirLock::exclusive(dir)? else {
        anyhow::bail!(
            "another nodus process (a server or an import) is using {}; stop it and run \
             `nodus gc` again",
            dir.display()
        );
    };
    super::runtime()?.block_on(async {
        let db = args.data.open().await?;
        let blobs = crate::blobs::Blobs::open(dir)?;
        let mut tx = db.begin_write().await?;
        let collected = store::blobs::collect(&mut tx).await?;
        let keep: std::collections::HashSet<String> =
            store::blobs::all(&mut tx).await?.into_iter().collect();
        let uploading: std::collections::HashSet<i64> = store::recordings::uploads(&mut *tx)
            .await?
            .into_iter()
            .collect();
        if args.dry_run {
            tx.rollback().await?;
        } else {
            tx.commit().await?;
        }
        let mut swept = blobs.sweep(&keep, !args.dry_run)?;
        let staged = blobs.sweep_uploads(&uploading, !args.dry_run)?;
        swept.files += staged.files;
        swept.bytes += staged.bytes;
        let bytes: i64 = collected.blobs.iter().map(|b| b.size_bytes).sum();
        println!(
            "{}{} blob records that nothing refers to ({bytes} bytes) and {} cached derived \
             images; {} files ({} bytes) {}",
            if args.dry_run {
                "would remove "
            } else {
                "removed "
            },
            collected.blobs.len(),
            collected.derived,
            swept.files,
            swept.bytes,
            if args.dry_run {
                "would be deleted"
            } else {
                "deleted"
            },
        );
        db.close().await;
        Ok(())
    })
}

/// `nodus migrate`.
pub fn migrate(dir: DataDir) -> anyhow::Result<()> {
    super::runtime()?.block_on(async {
        let db = dir.open().await?;
        let applied = store::health::applied_migrations(db.read()).await?;
        println!(
            "database {} is at schema version {}",
            dir.data_dir.join("nodus.db").display(),
            applied.last().copied().unwrap_or(0)
        );
        db.close().await;
        Ok(())
    })
}

/// `nodus user …`.
pub fn user(cmd: UserCommand) -> anyhow::Result<()> {
    super::runtime()?.block_on(async {
        match cmd {
            UserCommand::Create {
                dir,
                username,
                role,
                display_name,
                password_stdin,
            } => {
                let role = Role::parse(&role)
                    .ok_or_else(|| anyhow::anyhow!("--role must be admin, operator or viewer"))?;
                if let Some(reason) = accounts::username_problem(&username) {
                    anyhow::bail!("--username {reason}");
                }
                let password = if password_stdin {
                    Some(read_password()?)
                } else {
                    None
                };
                let db = dir.open().await?;
                let id =
                    accounts::create_user(&db, &username, &display_name, role, password.as_deref())
                        .await?;
                println!("created user {username} (id {id}, {})", role.as_str());
                db.close().await;
            }
            UserCommand::SetPassword { dir, username } => {
                let password = read_password()?;
                let db = dir.open().await?;
                let mut user = store::users::by_username(db.read(), &username)
                    .await?
                    .ok_or_else(|| anyhow::anyhow!("no user {username}"))?;
                user.password_hash = Some(crate::auth::hash_password(&password)?);
                let mut tx = db.begin_write().await?;
                store::users::update(&mut tx, &user).await?;
                tx.commit().await?;
                println!("password of {username} set");
                db.close().await;
            }
            UserCommand::List { dir } => {
                let db = dir.open().await?;
                let (users, _) = store::users::list(db.read(), Window::all()).await?;
                println!("{:>5}  {:<24} {:<9} state", "id", "username", "role");
                for u in users {
                    let state = if u.disabled { "disabled" } else { "active" };
                    println!("{:>5}  {:<24} {:<9} {state}", u.user_id, u.username, u.role);
                }
                db.close().await;
            }
        }
        Ok(())
    })
}

/// `nodus token …`.
pub fn token(cmd: TokenCommand) -> anyhow::Result<()> {
    super::runtime()?.block_on(async {
        match cmd {
            TokenCommand::Create {
                dir,
                username,
                name,
                expires_in_days,
            } => {
                let db = dir.open().await?;
                let user = store::users::by_username(db.read(), &username)
                    .await?
                    .ok_or_else(|| anyhow::anyhow!("no user {username}"))?;
                let (_, token) =
                    accounts::create_token(&db, user.user_id, &name, expires_in_days).await?;
                println!("{token}");
                db.close().await;
            }
            TokenCommand::List { dir } => {
                let db = dir.open().await?;
                let (tokens, _) = store::tokens::list(db.read(), None, Window::all()).await?;
                println!("{:<10} {:>5}  {:<8} name", "id", "user", "state");
                for t in tokens {
                    let state = if t.revoked_at.is_some() {
                        "revoked"
                    } else {
                        "active"
                    };
                    println!("{:<10} {:>5}  {:<8} {}", t.prefix, t.user_id, state, t.name);
                }
                db.close().await;
            }
            TokenCommand::Revoke { dir, id } => {
                let db = dir.open().await?;
                let t = store::tokens::by_prefix(db.read(), &id)
                    .await?
                    .ok_or_else(|| anyhow::anyhow!("no token {id}"))?;
                let mut tx = db.begin_write().await?;
                store::tokens::revoke(&mut tx, t.api_token_id).await?;
                tx.commit().await?;
                println!("revoked token {id}");
                db.close().await;
            }
        }
        Ok(())
    })
}

/// The first line of standard input, checked against the password rules.
fn read_password() -> anyhow::Result<String> {
    let mut input = String::new();
    std::io::stdin().read_to_string(&mut input)?;
    let password = input.lines().next().unwrap_or("").to_string();
    if let Some(reason) = accounts::password_problem(&password) {
        anyhow::bail!("the password {reason}");
    }
    Ok(password)
}
