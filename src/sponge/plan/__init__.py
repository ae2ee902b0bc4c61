"""Coverage planning: candidate presses, their predicted coverage, a set cover and a tour."""
