//! Modifier stage: antagonist (Eq. 1) and agonist (Eqs. 3-5) corrections per motion (built by the stages issue).
