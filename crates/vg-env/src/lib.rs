//! The grasp environment: objects, observation, reward (Eq. 4-17), metrics and the parallel env pool.
