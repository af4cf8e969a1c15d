"""The learner: associative memory, LWR, learning loops and staged transfer."""
