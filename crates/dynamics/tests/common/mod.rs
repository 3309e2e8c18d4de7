pub mod tape_text;
