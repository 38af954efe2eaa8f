"""Demonstration data: LeRobot v3.0 datasets (write, read, validate) and training windows.

Public API (import from the submodules named here; this package imports nothing heavy itself):

Writing (``upp.data.writer``, ``upp.data.episode``)
    push_features(table_hw=(240, 320), wrist_hw=(240, 320), prompt_image_size=None) -> dict
        The LeRobot feature spec of upp's datasets (keys from ``upp.keys``); the prompt's image
        size (width, height) is recorded in ``features["observation.prompt"]["info"]``.
    Episode(task, data: dict[key, (T, ...) array], scene_seed=None, metadata={})
    Episode.push(prompt, *, table, wrist, state, action, env_state, scene_seed=None, metadata=None)
        Images (T, H, W, 3) uint8, state/action (T, 7), env_state (T, MAX_OBJECTS * 4); the
        prompt's u1, u2 pixels go on every frame as ``observation.prompt``, the skill becomes the
        LeRobot task string.
    LeRobotWriter(root, features=None, *, fps=10, robot_type=None, video=VideoOptions(),
                  chunks_size=1000, data_files_size_in_mb=100, video_files_size_in_mb=200)
        Creates ``root`` (if it has no meta/info.json) or resumes it. Context manager.
        .add_episode(episode) -> int           one atomic commit; returns the episode index
        .add_frame(frame: dict[key, array]); .save_episode(task, scene_seed=None, metadata=None) -> int
        .discard_episode()                     drop buffered frames
        .recorded_seeds(task=None) -> frozenset[int]   scenes already recorded (resume skips them)
        .num_episodes, .num_frames, .features, .fps, .close()
        Adding a (task, scene_seed) already recorded raises ValueError. One writer per dataset
        (lock file); several collection workers send Episodes to the one writer process.
    VideoOptions(codec="libsvtav1" | "h264", crf=30, gop=2, preset=None, threads=None)

Reading and validation (``upp.data.reader``)
    LeRobotReader(root)  parses and cross-checks the metadata (raises DatasetError)
        .info, .tasks (task string -> task_index), .episodes (DataFrame, one row per episode),
        .stats, .fps, .features, .video_keys, .num_episodes, .num_frames, .episode_tasks(),
        .task_counts(), .read_columns(keys) -> dict[key, (N, D) array],
        .episode_frames(key, episode_index, size_hw=None) -> iterator of (H, W, 3) uint8,
        .validate(decode=False)  opens every parquet and mp4 and checks counts, timestamps and values
    DatasetError(path, problem)   ValueError naming the file and the problem

Training (``upp.data.cache``, ``upp.data.windows``, ``upp.data.datamodule``)
    FrameCache.build_or_load(reader, key, height, width, cache_dir) -> FrameCache
        every frame of camera ``key`` decoded once into ``cache_dir/<key>_<H>x<W>.u8``
        (memory-mapped uint8 (N, 3, H, W), row = global frame index; rebuilt when the dataset's
        fingerprint changes). Picklable by path for DataLoader workers.
    episode_table(reader, prompts_px, image_hw) -> EpisodeTable (starts, lengths, tasks, goals, task_indices)
    select_episodes(table, tasks) -> episode indices;  split_episodes(episodes, tasks, val_fraction, seed)
        -> (train, val) by episode, seeded, stratified by task
    normalization_stats(arrays, table, episodes) -> {key: {min, max, mean, std}} (torch, (D,))
    WindowDataset(arrays, frames, table, episodes, n_obs_steps, horizon)
        ds[i] / ds.__getitems__(indices) -> dict keyed exactly as ``upp.keys`` documents (images
        uint8 (T_obs, 3, H, W)); DataLoaders use ``collate_fn=collate_batch``.
    PushDataModule(root, tasks="all", val_fraction=0.1, batch_size=32, num_workers=4, n_obs_steps=2,
                   horizon=16, image_height=240, image_width=320, seed=0, cache_root="outputs/cache")
        .setup(stage) validates, filters, splits, builds the caches; .stats (train split);
        .train_dataloader(), .val_dataloader(). Hydra: ``conf/data/lerobot.yaml``.

Helpers
    upp.fileio.atomic_write_text(path, text)       replace a file atomically (tmp, fsync, rename)
    upp.data.stats.vector_stats / image_stats / aggregate   LeRobot-layout feature statistics
    upp.data.video.encode_video / concat_videos / probe_video / decode_video

Command line: ``upp-data check PATH`` and ``upp-data show PATH --episode K --out FILE``
(``upp.data.cli``).
"""
